"""The rig link itself, shared by both sides: the datagrams of the rig protocol (the codec whose
committed test vectors every implementation reads), addresses, the limits both sides check by one
rule, and a fault-injecting relay for tests."""
