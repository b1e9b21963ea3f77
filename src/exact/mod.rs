//! Exact triply periodic minimal surfaces: the differential geometry of a field's zero set
//! ([`curvature`]), used to measure how far a periodic vector is from a minimal surface;
//! points of the exact Schwarz P, Schwarz D and Schoen gyroid ([`weierstrass`]) in the frame of
//! the nodal presets, from their Enneper–Weierstrass representation, with the complex
//! arithmetic ([`complex`]) and the elliptic integrals ([`elliptic`]) that it needs; and the
//! refinement of a periodic vector towards a minimal surface ([`refine`]) in the cosine basis
//! that the seed's space group allows ([`symmetry`], [`basis`]).
//!
//! The nodal forms of Table 1 only approximate the TPMS; this module holds what is needed to
//! know by how much, and to do better.

pub mod basis;
pub mod complex;
pub mod curvature;
pub mod curved;
pub mod elliptic;
pub mod refine;
pub mod symmetry;
pub mod weierstrass;
