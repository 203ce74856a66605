//! File formats of INTERFACE.md. To be written.
