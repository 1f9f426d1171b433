pub mod bench;
pub mod bound;
pub mod capmap;
pub mod kin;
pub mod place;
pub mod procedure;
pub mod reproduce;
pub mod warm;
