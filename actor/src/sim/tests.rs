//! Cross-module tests of the simulation.
