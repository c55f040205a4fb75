//! Cross-crate integration tests live in `tests/tests/`; this library is intentionally empty of
//! code so that the package can host them (a virtual workspace cannot own tests itself).
