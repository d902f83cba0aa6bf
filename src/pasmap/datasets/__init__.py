"""Dataset adapters: raw files -> pasmap records. One module per dataset."""
