// Mini-map channel against the oracle: OpenCV's cv::resize(..., INTER_AREA) on CV_32F.
#include <opencv2/imgproc.hpp>

#include "tests/test_util.h"

namespace galopp {
namespace {

struct Size3 {
  int h, w, l;
};

class InterArea : public ::testing::TestWithParam<Size3> {};

TEST_P(InterArea, MiniMapMatchesCvResize) {
  const auto [H, W, l] = GetParam();
  const int g = 2 * l + 1;
  EnvConfig c;
  c.map = "random";
  c.random_height = H;
  c.random_width = W;
  c.obstacle_density = 0.1;
  c.pool_size = 4;
  c.sensing_range = l;
  c.comm_range = 6;
  VecEnv env(c, 4, 17);
  // Random staleness so that every tap weight matters, then steps for realistic maps.
  auto maps = env.buffer(Buffer::kAgentMaps);
  maps.copy_(-torch::randint(0, 400, maps.sizes(), torch::kFloat32));
  double worst = 0;
  for (int k = 0; k < 6; ++k) {
    env.baseline_actions(kBaselineGS);
    env.step();
    for (int e = 0; e < 4; ++e) {
      const int map = env.buffer(Buffer::kMapId)[e].item<int>();
      const uint8_t* obst = env.pool().obstacles.data() + map * H * W;
      for (int i = 0; i < 4; ++i) {
        auto M = env.buffer(Buffer::kAgentMaps)[e][i].contiguous();
        cv::Mat img(H, W, CV_32F);
        for (int r = 0; r < H; ++r) {
          for (int col = 0; col < W; ++col) {
            // Obstacle cells of the rows are 0 in M; they read -1 (SPEC 8).
            img.at<float>(r, col) = obst[r * W + col] ? -1.0f : -M[r][col].item<float>() / 400.0f;
          }
        }
        cv::Mat dst;
        cv::resize(img, dst, cv::Size(g, g), 0, 0, cv::INTER_AREA);
        auto mini = env.obs()[e][i][1];
        for (int y = 0; y < g; ++y) {
          for (int x = 0; x < g; ++x) {
            const double d = std::abs(dst.at<float>(y, x) - mini[y][x].item<float>());
            worst = std::max(worst, d);
            ASSERT_LE(d, 1e-5) << H << "x" << W << "->" << g << " env " << e << " agent " << i << " pixel (" << y << ","
                               << x << "): cv " << dst.at<float>(y, x) << " galopp " << mini[y][x].item<float>();
          }
        }
      }
    }
  }
  RecordProperty("max_abs_error", std::to_string(worst));
}

INSTANTIATE_TEST_SUITE_P(Sizes, InterArea,
                         ::testing::Values(Size3{30, 30, 7}, Size3{30, 30, 5}, Size3{30, 30, 6}, Size3{17, 23, 3},
                                           Size3{64, 48, 7}, Size3{15, 15, 7}, Size3{31, 29, 4}),
                         [](const auto& info) {
                           return std::to_string(info.param.h) + "x" + std::to_string(info.param.w) + "_to_" +
                                  std::to_string(2 * info.param.l + 1);
                         });

}  // namespace
}  // namespace galopp
