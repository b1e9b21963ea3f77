//! Tilings of the hyperbolic plane laid onto the exact P, D and G (the paper's Fig. 10): the
//! conformal map from the Poincaré disk onto each surface ([`map`]).

pub mod map;

pub use map::SurfaceMap;
