//! navfleet learner library: networks on tch, DQN and A2C, replay, checkpoints, metrics.
