//! critic
