//! The simulated world: dynamics, cameras, VIO, virtual Tello (skeleton until the runtime issue).
