"""Training: the devices and their layouts (`devices`), the compiled program (`program`, and the
actor/learner `pipeline`), resume (`resume`) and the host loop around the chunks (`trainer`)."""
