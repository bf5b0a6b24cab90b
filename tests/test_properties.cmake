# Included by ctest after the discovered tests (tests/CMakeLists.txt): properties of single
# gtest cases. Trainer.ShortRunBeatsRandomSearch trains 75 updates on 2 torch threads (~350 s
# on 2 cores alone, 636 s beside other tests): a high COST starts it first and PROCESSORS 2
# keeps the other tests off its cores meanwhile; the label `learning` lets
# scripts/sanitize.sh leave it out (instrumented, it alone outlasted CI's 90 minutes).
set_tests_properties(Trainer.ShortRunBeatsRandomSearch PROPERTIES COST 100000 PROCESSORS 2 LABELS learning)
