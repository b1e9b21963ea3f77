//! Exact triply periodic minimal surfaces: the differential geometry of a field's zero set
//! ([`curvature`]), used to measure how far a periodic vector is from a minimal surface.
//!
//! The nodal forms of Table 1 only approximate the TPMS; this module holds what is needed to
//! know by how much, and to do better.

pub mod curvature;
