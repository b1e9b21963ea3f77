//! Deep, long and cyclic model files; what `check` must know; unreadable input.
