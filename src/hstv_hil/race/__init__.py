"""Virtual races (the paper's stage 1): courses driven against the clock, blind campaigns
comparing steering laws, an automatic driver, and the report (docs/races.md)."""
