// The synthetic dataset generators on tiny configurations: what they write reads back through the data/ readers
// with consistent shapes, counts and annotations, depth agrees with an independent render of the read-back model
// at the read-back pose, and the output is a function of the seed.
#include "data/synth.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "data/bop.h"
#include "data/cambridge.h"
#include "data/event_camera.h"
#include "data/synth_gt_info.h"
#include "render/renderer.h"
#include "test_support.h"

namespace vkp {
namespace {

namespace fs = std::filesystem;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Every file under `root` (relative path -> bytes).
std::map<std::string, std::string> tree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) files[fs::relative(e.path(), root).string()] = slurp(e.path());
  return files;
}

synth::BopSynthConfig tiny_bop(uint64_t seed) {
  synth::BopSynthConfig c;
  c.seed = seed;
  c.width = 96, c.height = 72;
  c.obj_ids = {1, 2, 3, 6};
  c.images_per_scene = 3;
  c.objects_per_image = 3;
  c.occlusion_probability = 1.0;
  c.z_min_mm = 300, c.z_max_mm = 500;
  return c;
}

// The BOP toolkit's box (misc.calc_2d_bbox): [x_min, y_min, x_max - x_min, y_max - y_min].
std::array<int, 4> box_of(const data::ImageU8& m) {
  int x0 = m.width, y0 = m.height, x1 = -1, y1 = -1;
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x)
      if (m.at(x, y)) x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
  if (x1 < 0) return {-1, -1, -1, -1};
  return {x0, y0, x1 - x0, y1 - y0};
}

class SynthTest : public test::TempDirTest {
 protected:
  struct Landmarks {
    std::string dir;
    std::vector<cambridge::Frame> train, test;
  };
  // A small Cambridge scene (4 buildings, focal length 7/8 of the width) written under `name` and read back.
  Landmarks landmarks(const std::string& name, synth::LandmarksSynthConfig c) {
    c.fx = c.fy = 7.0 * c.width / 8.0;
    c.buildings = 4;
    Landmarks l{path(name), {}, {}};
    synth::generate_landmarks(l.dir, c, test::device());
    l.train = cambridge::read_frames(l.dir + "/dataset_train.txt");
    l.test = cambridge::read_frames(l.dir + "/dataset_test.txt");
    return l;
  }
};

TEST_F(SynthTest, BopRoundTripsThroughTheReaders) {
  const synth::BopSynthConfig c = tiny_bop(11);
  const std::string root = path("bop");
  synth::generate_bop(root, c, test::device());

  const bop::ModelsInfo info = bop::read_models_info(bop::models_info_path(root));
  ASSERT_EQ(info.size(), 4u);
  // An independent render of each read-back model at each read-back pose, for the depth check.
  Renderer renderer(test::device());
  std::map<int, int> mesh_of;
  for (const auto& [id, m] : info) mesh_of[id] = renderer.add_mesh(load_mesh(bop::model_path(root, id)));
  EXPECT_TRUE(fs::exists(fs::path(root) / "camera.json"));

  size_t occluded = 0, instances = 0, truncated = 0;
  for (const std::string split : {"train", "test"}) {
    const std::string dir = bop::scene_dir(root, split, 0);
    const bop::Scene scene = bop::read_scene(dir);
    ASSERT_EQ(scene.gt.size(), 3u);
    for (const auto& [im_id, gts] : scene.gt) {
      SCOPED_TRACE(fmt::format("{} image {}", split, im_id));
      ASSERT_EQ(gts.size(), 3u);
      std::set<int> ids;
      for (const auto& g : gts) ids.insert(g.obj_id);
      EXPECT_EQ(ids.size(), 3u) << "distinct objects per image";
      const bop::CameraInfo& cam = scene.camera.at(im_id);
      EXPECT_NEAR(cam.K(0, 0), 572.4114 * 96 / 640, 1e-6);
      EXPECT_EQ(cam.depth_scale, c.depth_scale);
      const data::ImageU8 rgb = bop::read_rgb(bop::rgb_path(dir, im_id));
      EXPECT_EQ(rgb.width, 96);
      EXPECT_EQ(rgb.height, 72);
      const data::ImageF32 depth = bop::read_depth(bop::depth_path(dir, im_id), cam.depth_scale);
      const auto& infos = scene.gt_info.at(im_id);
      ASSERT_EQ(infos.size(), 3u);
      std::vector<data::ImageU8> masks, visible;
      for (size_t k = 0; k < 3; ++k) {
        masks.push_back(bop::read_mask(bop::mask_path(dir, im_id, int(k))));
        visible.push_back(bop::read_mask(bop::mask_visib_path(dir, im_id, int(k))));
      }
      for (size_t k = 0; k < 3; ++k) {
        const bop::GtInfo& gi = infos[k];
        int all = 0, vis = 0, hidden_by_other = 0, hidden = 0;
        for (size_t i = 0; i < masks[k].pixels.size(); ++i) {
          all += masks[k].pixels[i] != 0;
          vis += visible[k].pixels[i] != 0;
          EXPECT_TRUE(!visible[k].pixels[i] || masks[k].pixels[i]) << "mask_visib inside mask";
          if (masks[k].pixels[i] && !visible[k].pixels[i]) {
            ++hidden;
            for (size_t o = 0; o < 3; ++o) hidden_by_other += o != k && visible[o].pixels[i];
          }
        }
        // px_count_all is the whole silhouette, the part outside the image too (the toolkit's calc_gt_info.py);
        // every silhouette pixel inside the image has depth (the object's or an occluder's).
        const std::array<int, 4> in_image = box_of(masks[k]);
        const bool cut = in_image[0] == 0 || in_image[1] == 0 || in_image[0] + in_image[2] == 95 ||
                         in_image[1] + in_image[3] == 71;
        EXPECT_GE(gi.px_count_all, all);
        if (!cut) EXPECT_EQ(gi.px_count_all, all);
        EXPECT_EQ(gi.px_count_valid, all);
        EXPECT_EQ(gi.px_count_visib, vis);
        EXPECT_EQ(hidden_by_other, hidden) << "every hidden pixel is another object's visible pixel";
        EXPECT_GE(gi.visib_fract, 0.0);
        EXPECT_LE(gi.visib_fract, 1.0);
        if (gi.px_count_all > 0) {
          EXPECT_NEAR(gi.visib_fract, double(vis) / gi.px_count_all, 1e-12);
        }
        EXPECT_EQ(gi.visib_fract < 1.0, hidden > 0 || gi.px_count_all > all || all == 0);
        EXPECT_EQ(gi.bbox_visib, box_of(visible[k]));
        if (vis > 0) {
          // bbox_obj holds the mask's box, and reaches past the image exactly where the silhouette does.
          EXPECT_LE(gi.bbox_obj[0], in_image[0]);
          EXPECT_LE(gi.bbox_obj[1], in_image[1]);
          EXPECT_GE(gi.bbox_obj[0] + gi.bbox_obj[2], in_image[0] + in_image[2]);
          EXPECT_GE(gi.bbox_obj[1] + gi.bbox_obj[3], in_image[1] + in_image[3]);
          const bool past = gi.bbox_obj[0] < 0 || gi.bbox_obj[1] < 0 || gi.bbox_obj[0] + gi.bbox_obj[2] > 95 ||
                            gi.bbox_obj[1] + gi.bbox_obj[3] > 71;
          EXPECT_EQ(past, gi.px_count_all > all);
          truncated += past;
        } else {
          EXPECT_EQ(gi.bbox_obj, (std::array<int, 4>{-1, -1, -1, -1}));
        }
        occluded += hidden > 0;
        ++instances;

        // Depth at the visible pixels = this object's own depth, rendered again from the files.
        RenderItem item;
        item.mesh = mesh_of.at(gts[k].obj_id);
        std::array<double, 9> R;
        for (int r = 0; r < 3; ++r)
          for (int col = 0; col < 3; ++col) R[size_t(3 * r + col)] = gts[k].R_m2c(r, col);
        const Eigen::Vector3d t = gts[k].t_m2c_m * 1e3;
        item.pose = make_pose(R, {t[0], t[1], t[2]});
        item.intrinsics = {cam.K(0, 0), cam.K(1, 1), cam.K(0, 2), cam.K(1, 2)};
        const RenderedImage ref = renderer.render({item}, 96, 72)[0];
        size_t compared = 0, mask_disagree = 0;
        for (size_t i = 0; i < ref.mask.size(); ++i) {
          mask_disagree += (ref.mask[i] > 0.5f) != (masks[k].pixels[i] != 0);
          if (!visible[k].pixels[i] || !(ref.mask[i] > 0.5f)) continue;
          ++compared;
          EXPECT_NEAR(depth.pixels[i] * 1e3, ref.depth[i], c.depth_scale / 2 + 1e-3) << "pixel " << i;
        }
        EXPECT_LE(double(mask_disagree), 0.02 * all + 2);
        EXPECT_GE(compared + 3, size_t(vis) * 9 / 10);
      }
    }
  }
  EXPECT_EQ(instances, 18u);
  EXPECT_GT(occluded, 0u) << "with occlusion_probability 1 some instance is occluded";
  EXPECT_GT(truncated, 0u) << "objects up to 200 mm at 300 mm in a 96x72 image: some is cut by the border";
}

// scene_gt_info by hand on an 8x6 image (canvas 24x18, the image at (8, 6) in it), as the BOP toolkit's
// calc_gt_info.py and misc.calc_2d_bbox compute it.
TEST(SynthGtInfo, BoxesAndCountsAsTheToolkit) {
  auto canvas_with = [](int x0, int y0, int x1, int y1) {  // image coordinates, inclusive
    data::ImageU8 c(24, 18, 1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) c.at(x + 8, y + 6) = 255;
    return c;
  };
  const std::vector<bool> depth(48, true);
  // Inside the image, 3 pixels wide (x 2..4) and 2 high (y 1..2): w = 4 - 2 = 2, h = 1.
  const data::ImageU8 inside = canvas_with(2, 1, 4, 2);
  const data::ImageU8 inside_mask = synth::image_part(inside, 8, 6);
  EXPECT_EQ(inside_mask.at(2, 1), 255);
  EXPECT_EQ(inside_mask.at(5, 1), 0);
  bop::GtInfo g = synth::gt_info_of_canvas(inside, inside_mask, depth);
  EXPECT_EQ(g.bbox_obj, (std::array<int, 4>{2, 1, 2, 1}));
  EXPECT_EQ(g.bbox_visib, (std::array<int, 4>{2, 1, 2, 1}));
  EXPECT_EQ(g.px_count_all, 6);
  EXPECT_EQ(g.px_count_valid, 6);
  EXPECT_EQ(g.px_count_visib, 6);
  EXPECT_EQ(g.visib_fract, 1.0);
  EXPECT_EQ(synth::mask_box(inside_mask), (std::array<int, 4>{2, 1, 2, 1}));

  // Cut by the left border: x -3..1, y 2..3 is 10 pixels, 4 in the image, of which 3 have depth.
  const data::ImageU8 cut = canvas_with(-3, 2, 1, 3);
  const data::ImageU8 cut_mask = synth::image_part(cut, 8, 6);
  std::vector<bool> holed = depth;
  holed[size_t(3 * 8 + 1)] = false;  // pixel (1, 3)
  g = synth::gt_info_of_canvas(cut, cut_mask, holed);
  EXPECT_EQ(g.px_count_all, 10);
  EXPECT_EQ(g.px_count_visib, 4);
  EXPECT_EQ(g.px_count_valid, 3);
  EXPECT_DOUBLE_EQ(g.visib_fract, 0.4);
  EXPECT_EQ(g.bbox_obj, (std::array<int, 4>{-3, 2, 4, 1}));
  EXPECT_EQ(g.bbox_visib, (std::array<int, 4>{0, 2, 1, 1}));

  // Wholly outside (below the image): a silhouette, nothing visible, both boxes -1.
  const data::ImageU8 outside = canvas_with(1, 7, 3, 9);
  g = synth::gt_info_of_canvas(outside, synth::image_part(outside, 8, 6), depth);
  EXPECT_EQ(g.px_count_all, 9);
  EXPECT_EQ(g.px_count_visib, 0);
  EXPECT_EQ(g.px_count_valid, 0);
  EXPECT_EQ(g.visib_fract, 0.0);
  EXPECT_EQ(g.bbox_obj, (std::array<int, 4>{-1, -1, -1, -1}));
  EXPECT_EQ(g.bbox_visib, (std::array<int, 4>{-1, -1, -1, -1}));
  test::expect_error([&] { synth::image_part(outside, 8, 5); }, {"24x18 canvas for a 8x5 image"});
}

// --instances-per-object 2: each chosen object twice per image, all annotated, with their own masks.
TEST_F(SynthTest, BopPlacesSeveralInstancesOfOneObject) {
  synth::BopSynthConfig c = tiny_bop(3);
  c.splits = {"test"};
  c.images_per_scene = 2;
  c.objects_per_image = 2;
  c.instances_per_object = 2;
  synth::generate_bop(path("bop"), c, test::device());
  const bop::Scene scene = bop::read_scene(bop::scene_dir(path("bop"), "test", 0));
  for (const auto& [im_id, gts] : scene.gt) {
    ASSERT_EQ(gts.size(), 4u);
    std::map<int, int> count;
    for (const auto& g : gts) ++count[g.obj_id];
    EXPECT_EQ(count.size(), 2u);
    for (const auto& [obj_id, n] : count) EXPECT_EQ(n, 2) << "object " << obj_id;
    EXPECT_NE((gts[0].t_m2c_m - gts[1].t_m2c_m).norm(), 0.0) << "two poses";
    ASSERT_EQ(scene.gt_info.at(im_id).size(), 4u);
    EXPECT_TRUE(fs::exists(bop::mask_visib_path(scene.dir, im_id, 3)));
  }
}

TEST_F(SynthTest, BopIsDeterministicBySeed) {
  synth::BopSynthConfig c = tiny_bop(5);
  c.width = 48, c.height = 36;
  c.splits = {"test"};
  c.images_per_scene = 2;
  synth::generate_bop(path("a"), c, test::device());
  synth::generate_bop(path("b"), c, test::device());
  c.seed = 6;
  synth::generate_bop(path("c"), c, test::device());
  const auto a = tree(path("a")), b = tree(path("b")), other = tree(path("c"));
  EXPECT_EQ(a.size(), b.size());
  EXPECT_TRUE(a == b) << "same seed, same bytes";
  EXPECT_NE(a.at("test/000000/rgb/000000.png"), other.at("test/000000/rgb/000000.png"));
  EXPECT_NE(a.at("test/000000/scene_gt.json"), other.at("test/000000/scene_gt.json"));
}

// --max-rotation-deg: every ground-truth rotation turns by at most the bound, and they still vary.
TEST_F(SynthTest, BopRotationsStayWithinMaxRotation) {
  synth::BopSynthConfig c = tiny_bop(7);
  c.width = 48, c.height = 36;
  c.splits = {"train"};
  c.images_per_scene = 6;
  c.max_rotation_deg = 25;
  synth::generate_bop(path("bop"), c, test::device());
  const bop::Scene scene = bop::read_scene(bop::scene_dir(path("bop"), "train", 0));
  double largest = 0;
  size_t count = 0;
  for (const auto& [im_id, instances] : scene.gt)
    for (const bop::GtInstance& g : instances) {
      const double angle_deg = Eigen::AngleAxisd(g.R_m2c).angle() * 180 / 3.141592653589793;
      EXPECT_LE(angle_deg, 25.0 + 0.05) << "image " << im_id << " object " << g.obj_id;
      largest = std::max(largest, angle_deg);
      ++count;
    }
  EXPECT_GE(count, 6u);
  EXPECT_GT(largest, 5.0) << "rotations should vary within the bound";
}

TEST_F(SynthTest, SequenceEventsAndLandmarksAreDeterministicBySeed) {
  auto run = [&](const std::string& name, uint64_t seed) {
    synth::SequenceSynthConfig s;
    s.seed = seed, s.width = 32, s.height = 24, s.obj_ids = {3}, s.frames = 3;
    synth::generate_sequence(path(name + "/seq"), s, test::device());
    synth::EventsSynthConfig e;
    e.seed = seed, e.width = 32, e.height = 24, e.fx = e.fy = 30, e.cx = 15.5, e.cy = 11.5, e.duration_s = 0.02;
    synth::generate_events(path(name + "/events"), e, test::device());
    synth::LandmarksSynthConfig l;
    l.seed = seed, l.width = 32, l.height = 18, l.fx = l.fy = 28, l.frames_per_sequence = 2, l.buildings = 3;
    l.train_sequences = l.test_sequences = 1;
    synth::generate_landmarks(path(name + "/landmarks"), l, test::device());
    return tree(path(name));
  };
  const auto a = run("a", 9), b = run("b", 9), c = run("c", 10);
  EXPECT_TRUE(a == b) << "same seed, same bytes";
  for (const char* f : {"seq/test/000000/scene_gt.json", "seq/test/000000/rgb/000000.png", "events/events.txt",
                        "events/groundtruth.txt", "landmarks/dataset_train.txt", "landmarks/seq1/frame00001.png"})
    EXPECT_NE(a.at(f), c.at(f)) << f;
}

// Several scenes per object: object k's come as scenes k n .. k n + n - 1, each on its own trajectory and
// background; the first of each keeps the bytes of the one-scene-per-object run. Another split with the same
// seed has the same objects on new trajectories.
TEST_F(SynthTest, SequenceScenesPerObjectAreNumberedByObjectAndDiffer) {
  synth::SequenceSynthConfig c;
  c.seed = 4, c.width = 32, c.height = 24, c.obj_ids = {3, 6}, c.frames = 2;
  synth::generate_sequence(path("one"), c, test::device());
  c.scenes_per_object = 2;
  synth::generate_sequence(path("two"), c, test::device());
  const auto one = tree(path("one")), two = tree(path("two"));
  for (int scene = 0; scene < 4; ++scene) {
    const bop::Scene s = bop::read_scene(bop::scene_dir(path("two"), "test", scene));
    ASSERT_EQ(s.gt.size(), 2u) << scene;
    EXPECT_EQ(s.gt.at(0)[0].obj_id, scene < 2 ? 3 : 6) << scene;
  }
  EXPECT_FALSE(fs::exists(bop::scene_dir(path("two"), "test", 4)));
  EXPECT_EQ(one.at("test/000000/scene_gt.json"), two.at("test/000000/scene_gt.json"));
  EXPECT_EQ(one.at("test/000001/scene_gt.json"), two.at("test/000002/scene_gt.json"));
  EXPECT_EQ(one.at("test/000001/rgb/000000.png"), two.at("test/000002/rgb/000000.png"));
  EXPECT_NE(two.at("test/000000/scene_gt.json"), two.at("test/000001/scene_gt.json"));
  EXPECT_NE(two.at("test/000002/rgb/000000.png"), two.at("test/000003/rgb/000000.png"));
  c.scenes_per_object = 1;
  c.split = "train";
  synth::generate_sequence(path("one"), c, test::device());
  const auto both = tree(path("one"));
  EXPECT_NE(both.at("test/000000/scene_gt.json"), both.at("train/000000/scene_gt.json"));
  EXPECT_EQ(one.at("models/obj_000003.ply"), both.at("models/obj_000003.ply"));
  c.scenes_per_object = 0;
  test::expect_error([&] { synth::generate_sequence(path("zero"), c, test::device()); }, {"--scenes-per-object 0"});
}

TEST_F(SynthTest, SequenceIsSmoothAndComplete) {
  synth::SequenceSynthConfig c;
  c.seed = 2;
  c.width = 64, c.height = 48;
  c.obj_ids = {6};
  c.frames = 12;
  const std::string root = path("seq");
  synth::generate_sequence(root, c, test::device());
  const bop::Scene scene = bop::read_scene(bop::scene_dir(root, "test", 0));
  ASSERT_EQ(scene.gt.size(), 12u);
  for (int im = 0; im < 12; ++im) {
    ASSERT_EQ(scene.gt.at(im).size(), 1u);
    EXPECT_EQ(scene.gt.at(im)[0].obj_id, 6);
    EXPECT_TRUE(fs::exists(bop::rgb_path(scene.dir, im)));
    EXPECT_TRUE(fs::exists(bop::depth_path(scene.dir, im)));
    EXPECT_TRUE(fs::exists(bop::mask_visib_path(scene.dir, im, 0)));
    EXPECT_GT(scene.gt_info.at(im)[0].px_count_visib, 0) << "object in view at frame " << im;
    if (im == 0) continue;
    // At 30 fps the pose moves a little per frame: under 5 degrees and 30 mm.
    const auto& a = scene.gt.at(im - 1)[0];
    const auto& b = scene.gt.at(im)[0];
    const double angle = Eigen::AngleAxisd(b.R_m2c * a.R_m2c.transpose()).angle() * 180 / M_PI;
    EXPECT_LT(angle, 5.0);
    EXPECT_GT(angle, 0.0);
    EXPECT_LT((b.t_m2c_m - a.t_m2c_m).norm(), 0.03);
  }
}

TEST(SynthEventSimulator, StaticSceneGivesNoEventsExceptNoise) {
  synth::EventSimConfig cfg;
  synth::EventSimulator sim(16, 12, cfg);
  const std::vector<float> frame(16 * 12, 0.4f);
  EXPECT_TRUE(sim.add_frame(0.0, frame).empty());
  for (int k = 1; k <= 10; ++k) EXPECT_TRUE(sim.add_frame(k * 0.001, frame).empty());

  cfg.noise_rate_hz = 50;  // 192 pixels x 50 Hz x 1 s: Poisson with mean 9600
  synth::EventSimulator noisy(16, 12, cfg);
  noisy.add_frame(0.0, frame);
  size_t count = 0, on = 0;
  for (int k = 1; k <= 100; ++k)
    for (const auto& e : noisy.add_frame(k * 0.01, frame)) {
      ++count, on += e.polarity;
      EXPECT_GT(e.t_s, (k - 1) * 0.01 - 1e-12);
      EXPECT_LE(e.t_s, k * 0.01 + 1e-12);
    }
  EXPECT_NEAR(double(count), 9600.0, 5 * std::sqrt(9600.0));
  EXPECT_NEAR(double(on) / double(count), 0.5, 0.05);
}

TEST(SynthEventSimulator, BrightnessStepFiresInterpolatedEventsOfTheRightPolarity) {
  synth::EventSimConfig cfg;
  cfg.contrast_sigma = 0;  // C = 0.2 exactly
  const int w = 16, h = 12;
  synth::EventSimulator sim(w, h, cfg);
  auto inside = [](int x, int y) { return x >= 4 && x < 9 && y >= 3 && y < 7; };
  std::vector<float> dark(w * h, 0.2f), bright = dark, darker = dark;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (inside(x, y)) bright[size_t(y * w + x)] = 0.6f, darker[size_t(y * w + x)] = 0.1f;
  sim.add_frame(1.0, dark);

  // Up: log(0.6 + eps) - log(0.2 + eps) = 1.0969 crosses 5 levels of 0.2, the k-th at fraction 0.2 k / 1.0969.
  const double eps = 1e-3, l_dark = std::log(0.2f + eps), l_bright = std::log(0.6f + eps),
               l_darker = std::log(0.1f + eps);
  const int ups = int(std::floor((l_bright - l_dark) / 0.2));
  ASSERT_EQ(ups, 5);
  const auto up = sim.add_frame(1.01, bright);
  ASSERT_EQ(up.size(), size_t(ups * 20));
  std::map<std::pair<int, int>, std::vector<double>> times;
  for (const auto& e : up) {
    EXPECT_TRUE(inside(e.x, e.y)) << e.x << "," << e.y;
    EXPECT_EQ(e.polarity, 1);
    times[{e.x, e.y}].push_back(e.t_s);
  }
  EXPECT_EQ(times.size(), 20u);
  for (const auto& [px, ts] : times) {
    ASSERT_EQ(ts.size(), size_t(ups));
    for (int k = 1; k <= ups; ++k) EXPECT_NEAR(ts[size_t(k - 1)], 1.0 + 0.01 * (0.2 * k) / (l_bright - l_dark), 1e-9);
  }
  for (size_t i = 1; i < up.size(); ++i) EXPECT_LE(up[i - 1].t_s, up[i].t_s) << "sorted by time";

  // Down to 0.1: from the last event's level l_dark + 5 * 0.2, the crossings of l_dark + 4 * 0.2, ... above l_darker.
  const double ref = l_dark + ups * 0.2;
  const int downs = int(std::floor((ref - l_darker) / 0.2));
  ASSERT_EQ(downs, 8);
  const auto down = sim.add_frame(1.02, darker);
  ASSERT_EQ(down.size(), size_t(downs * 20));
  for (const auto& e : down) {
    EXPECT_TRUE(inside(e.x, e.y));
    EXPECT_EQ(e.polarity, 0);
    EXPECT_GT(e.t_s, 1.01);
    EXPECT_LE(e.t_s, 1.02);
  }
  // The first OFF event of a pixel: level ref - 0.2 on the line from l_bright to l_darker.
  EXPECT_NEAR(down[0].t_s, 1.01 + 0.01 * (l_bright - (ref - 0.2)) / (l_bright - l_darker), 1e-9);
}

TEST_F(SynthTest, EventsWritesAllFiveFiles) {
  synth::EventsSynthConfig c;
  c.seed = 4;
  c.width = 64, c.height = 48;
  c.fx = c.fy = 60, c.cx = 31.5, c.cy = 23.5;
  c.duration_s = 0.08;
  c.sim.noise_rate_hz = 0;
  const std::string dir = path("events");
  synth::generate_events(dir, c, test::device());
  size_t events = 0;
  double last = -1;
  event_camera::for_each_event(dir + "/events.txt", [&](const event_camera::Event& e) {
    ++events;
    EXPECT_LT(e.x, 64);
    EXPECT_LT(e.y, 48);
    EXPECT_GE(e.t_s, last);
    EXPECT_GT(e.t_s, 0.0);
    EXPECT_LE(e.t_s, 0.08 + 1e-9);
    last = e.t_s;
  });
  EXPECT_GT(events, 100u) << "the camera moves over a textured scene";
  const auto gt = event_camera::read_groundtruth(dir + "/groundtruth.txt");
  EXPECT_EQ(gt.size(), 17u);  // 0 .. 0.08 s at 200 Hz
  const auto images = event_camera::read_images(dir + "/images.txt");
  ASSERT_EQ(images.size(), 3u);  // 0, 0.04 and 0.08 s at 25 Hz
  for (const auto& im : images) {
    const data::ImageU8 frame = bop::read_rgb(dir + "/" + im.path);
    EXPECT_EQ(frame.width, 64);
    EXPECT_EQ(frame.height, 48);
  }
  const auto imu = event_camera::read_imu(dir + "/imu.txt");
  EXPECT_EQ(imu.size(), 81u);
  const auto calib = event_camera::read_calib(dir + "/calib.txt");
  EXPECT_EQ(calib.fx, 60);
  // The gyro agrees with the ground-truth rotation rate: angle of q_i^-1 q_{i+1} over 5 ms, against |gyro| between.
  for (size_t i = 0; i + 1 < gt.size(); ++i) {
    const double angle = gt[i].q.normalized().angularDistance(gt[i + 1].q.normalized());
    const double rate = angle / (gt[i + 1].t_s - gt[i].t_s);
    const size_t j = size_t(std::llround((gt[i].t_s + 0.0025) * 1000));
    EXPECT_NEAR(imu[j].gyro.norm(), rate, 0.02 * rate + 1e-3);
  }
  // At rest the accelerometer would read -g; here it reads -g plus the path's acceleration, so |a| stays near 9.81.
  for (const auto& s : imu) EXPECT_NEAR(s.accel.norm(), 9.81, 3.5);
}

TEST_F(SynthTest, LandmarksRoundTripsWithUprightWorldToCameraQuaternions) {
  synth::LandmarksSynthConfig c;
  c.seed = 1;
  c.width = 64, c.height = 36;
  c.train_sequences = 1, c.test_sequences = 1, c.frames_per_sequence = 3;
  const auto [dir, train, test_frames] = landmarks("landmarks", c);
  ASSERT_EQ(train.size(), 3u);
  ASSERT_EQ(test_frames.size(), 3u);
  EXPECT_EQ(train[0].image, "seq1/frame00001.png");
  EXPECT_EQ(test_frames[2].image, "seq2/frame00003.png");
  for (const auto* frames : {&train, &test_frames})
    for (const auto& f : *frames) {
      const data::ImageU8 im = bop::read_rgb(dir + "/" + f.image);
      EXPECT_EQ(im.width, 64);
      EXPECT_EQ(im.height, 36);
      EXPECT_NEAR(f.q.norm(), 1.0, 1e-9);
      EXPECT_NEAR(f.position_m.z(), 1.7, 0.2) << "eye height";
      // World z is up and the cameras are nearly upright: world -> camera maps up to about -y (OpenCV, y down).
      const Eigen::Vector3d up_in_camera = f.q.toRotationMatrix() * Eigen::Vector3d::UnitZ();
      EXPECT_LT(up_in_camera.y(), -0.95);
    }
}

// Cambridge Landmarks' held-out sequences are other walks over the area the training walks cover; a relocalizer can
// only be judged on places it was shown. Every held-out camera lies within 2 m of a training camera (the walks are
// about 20 m long).
TEST_F(SynthTest, LandmarksHeldOutWalksPassPlacesTheTrainingWalksSaw) {
  synth::LandmarksSynthConfig c;
  c.seed = 3;
  c.width = 32, c.height = 18;
  c.train_sequences = 3, c.test_sequences = 2, c.frames_per_sequence = 40;
  const auto [dir, train, held_out] = landmarks("landmarks_coverage", c);
  ASSERT_EQ(held_out.size(), 80u);
  double worst = 0, walk_length = 0;
  for (const auto& f : held_out) {
    double nearest = 1e9;
    for (const auto& t : train) nearest = std::min(nearest, (t.position_m - f.position_m).head<2>().norm());
    worst = std::max(worst, nearest);
  }
  for (size_t i = 1; i < 40; ++i) walk_length += (held_out[i].position_m - held_out[i - 1].position_m).norm();
  EXPECT_LT(worst, 2.0) << "a held-out camera is " << worst << " m from every training camera";
  EXPECT_GT(walk_length, 10.0) << "the held-out walk should cover the route, not stand still";
}

}  // namespace
}  // namespace vkp
