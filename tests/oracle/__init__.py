"""Independent reference solutions for the tests (written from the paper, not from forms/)."""
