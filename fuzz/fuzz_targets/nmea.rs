#![no_main]
// Placeholder: the module's owner replaces this with a real target.
libfuzzer_sys::fuzz_target!(|_data: &[u8]| {});
