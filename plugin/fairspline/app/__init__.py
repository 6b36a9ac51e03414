"""The application layer: the filter catalogue (:mod:`.catalogue`), the filters run on plain arrays
(:mod:`.pipeline`), the memory estimates (:mod:`.memory`) and the one job runner (:mod:`.jobs`)."""
