# Included by ctest after the discovered tests (tests/CMakeLists.txt): properties of single
# gtest cases. Trainer.ShortRunBeatsRandomSearch trains 75 updates (~350 s on 2 cores): a high
# COST starts it first, so the rest of the suite runs beside it instead of after it, and the
# label `learning` lets scripts/sanitize.sh leave it out (instrumented, it alone outlasted CI).
set_tests_properties(Trainer.ShortRunBeatsRandomSearch PROPERTIES COST 100000 LABELS learning)
