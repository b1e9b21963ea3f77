//! Degenerate models: constant fields, non-isolated intersections, non-finite samples, crystal cells.
