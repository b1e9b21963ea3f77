//! Jobs too big for the machine: refused up front, with the estimate and the flag.
