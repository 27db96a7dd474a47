//! Criterion benchmarks live in this package's `benches/` targets.
#![deny(unsafe_code, missing_docs)]
