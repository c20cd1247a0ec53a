//! Statistical tests for repeated-measures designs.
