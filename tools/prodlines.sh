#!/bin/sh
# Non-test lines of src/: every .rs file except */tests.rs and *_tests.rs, up to its first #[cfg(test)].
find src -name '*.rs' ! -name 'tests.rs' ! -name '*_tests.rs' | sort | while read f; do
  awk '/^#\[cfg\(test\)\]/{exit} {n++} END{print n+0}' "$f"
done | awk '{s+=$1} END{print s}'
