//! Output paths: clashes with inputs and with each other, formats, temp names, signals.
