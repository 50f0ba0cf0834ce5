"""Console tools (relpose_record_tum, relpose_synth_bag, relpose_replay)."""
