#include <gtest/gtest.h>
#include "stages/world_alignment/floor_refinement.h"
TEST(FloorRefinement, Placeholder) {}
