//! Issue 25's regression cases (files).
