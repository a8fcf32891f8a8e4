//! Suspension control laws in the loop and the suspension seed tables (seeds 001–004).
