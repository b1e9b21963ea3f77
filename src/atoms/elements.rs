//! The elements' symbols and masses: [`crate::model::elements`], re-exported here.

pub use crate::model::elements::{atomic_number, is_element, mass, symbol, SYMBOLS};
