"""The application layer: the filter catalogue (:mod:`.catalogue`), the filters run on plain arrays
(:mod:`.pipeline`), the memory estimates (:mod:`.memory`), the one job runner (:mod:`.jobs`) and the
optional dependencies (:mod:`.extras`)."""
