//! # dcm-py
//!
//! The `dcm` Python package: pyo3 bindings built into a wheel with maturin.
//!
//! Not implemented yet: this crate is a workspace member so that the dependency arrows of
//! `ARCHITECTURE.md` hold from the start; its work is tracked in the issue
//! "dcm-py: the Python package (pyo3 bindings, maturin wheel, pytest)".
