pub mod kin;
pub mod procedure;
