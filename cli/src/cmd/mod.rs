pub mod kin;
