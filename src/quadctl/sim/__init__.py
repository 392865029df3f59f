"""The fixed-step engine (SPEC section 7), its result object, and batches."""
