pub mod capmap;
pub mod kin;
pub mod procedure;
