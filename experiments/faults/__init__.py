"""The fault campaign (every injected fault kind on a VAF and an IAF-L trial) and the fault tables of every summary."""
