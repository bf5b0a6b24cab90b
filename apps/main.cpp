// galopp: the command line (apps/galopp.cpp).
#include "apps/cli.h"

int main(int argc, char** argv) { return galopp::cli_main(argc, argv); }
