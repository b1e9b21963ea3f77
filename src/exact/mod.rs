//! Exact triply periodic minimal surfaces: the differential geometry of a field's zero set
//! ([`curvature`]), used to measure how far a periodic vector is from a minimal surface, and
//! the refinement of a periodic vector towards one ([`refine`]) in the cosine basis that the
//! seed's space group allows ([`symmetry`], [`basis`]).
//!
//! The nodal forms of Table 1 only approximate the TPMS; this module holds what is needed to
//! know by how much, and to do better.

pub mod basis;
pub mod curvature;
pub mod refine;
pub mod symmetry;
