//! mpcrl
