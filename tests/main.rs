//! Integration tests of tubehex, one module per area.

mod readers; // skeleton readers and validation: shared data, self-made data, bad inputs, fuzzing
