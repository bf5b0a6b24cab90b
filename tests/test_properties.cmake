# Included by ctest after the discovered tests (tests/CMakeLists.txt): properties of single
# gtest cases. Trainer.ShortRunBeatsRandomSearch trains 75 updates on 2 torch threads (156 s
# alone on the 2-core machine, 352-636 s beside other tests): a high COST starts it first,
# PROCESSORS 2 keeps the other tests off its cores meanwhile, and the label `learning` lets
# scripts/sanitize.sh leave it out (instrumented, it alone outlasted CI's 90 minutes).
set_tests_properties(Trainer.ShortRunBeatsRandomSearch PROPERTIES COST 100000 PROCESSORS 2 LABELS learning)
