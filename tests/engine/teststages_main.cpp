// closecap-teststages: the closecap command line with the engine's test
// stages instead of the real ones (for tests that need a real child process).
#include "pipeline/cli.h"

int main(int argc, char** argv) { return closecap::RunCli(argc, argv, "closecap with test stages"); }
