//! The suspension seed tables.
