#include "pipeline/cli.h"

int main(int argc, char** argv) {
  return closecap::RunCli(argc, argv,
                          "closecap: close hand-object interactions from magnetic mocap and RGB-D");
}
