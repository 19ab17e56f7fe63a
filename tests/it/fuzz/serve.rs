//! Fuzz generators for issue 25 (serve).
