//! Tilings of the hyperbolic plane laid onto the exact P, D and G (the paper's Fig. 10): the
//! conformal map from the Poincaré disk onto each surface ([`map`]) and the Wythoff tilings of
//! the (2,4,6) triangle, mapped and reduced modulo the cube's translations ([`wythoff`]), and
//! drawn in the disk ([`disk`]).

pub mod disk;
pub mod map;
pub mod wythoff;

pub use map::SurfaceMap;
pub use wythoff::{MappedTiling, Sites, Wythoff, TILINGS};
