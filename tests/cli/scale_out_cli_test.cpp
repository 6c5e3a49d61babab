// Campaigns beyond one machine at the command line (docs/scale-out.md): point experiment, handoff
// experiment and approach shards, given as K/N or found by --shard auto in a Slurm array task's
// or a Kubernetes Indexed Job pod's variables, merged into the bytes of one run; a merge refuses
// a missing, damaged, foreign or extra shard with one line naming the file and the field and
// writes no report; --shard auto outside a batch system is refused with one line.
#include <nlohmann/json.hpp>

#include "tests/cli/cli_util.hpp"

namespace {

using namespace clitest;
using json = nlohmann::json;

std::vector<std::string> operator+(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

class ScaleOutCli : public CliTest {
 protected:
  // A command that must succeed (progress goes to stderr); its stdout.
  std::string succeed(const fs::path& cwd, const std::vector<std::string>& env, const std::vector<std::string>& args) {
    const Result r = run_in(cwd, env, args);
    EXPECT_EQ(r.status, 0) << r.err;
    return r.out;
  }
  // A merge that must be refused naming `source` and `field`, leaving `absent` unwritten.
  void refused(const fs::path& cwd, const std::vector<std::string>& args, const std::string& source, const std::string& field,
               const fs::path& absent) {
    expect_input_error(run_in(cwd, {}, args), source, 0, field);
    EXPECT_FALSE(fs::exists(cwd / absent)) << absent;
  }
};

// Slurm's variables for task `id` of an array of `count` tasks from `min`.
std::vector<std::string> slurm_task(int id, int min, int count) {
  return {"SLURM_ARRAY_TASK_ID=" + std::to_string(id), "SLURM_ARRAY_TASK_MIN=" + std::to_string(min),
          "SLURM_ARRAY_TASK_MAX=" + std::to_string(min + count - 1), "SLURM_ARRAY_TASK_COUNT=" + std::to_string(count),
          "SLURM_ARRAY_TASK_STEP=1"};
}

TEST_F(ScaleOutCli, PointExperimentShardsMergeToTheBytesOfOneRun) {
  const fs::path a = dir_ / "a", b = dir_ / "b";
  fs::create_directories(a);
  fs::create_directories(b);
  // One trial at each of two ranges: units 0 (6 m) and 1 (2 m), each shard renders one range.
  const std::vector<std::string> exp = {"point", "experiment", "--trials", "1", "--ranges", "6,2", "--spp", "1", "--correspondence", "match",
                                        "--out", "R"};
  const std::string table = succeed(a, {}, exp);
  // Two shards: a Slurm array's task (--array=10-11) and a Kubernetes Indexed Job's pod.
  succeed(b, slurm_task(10, 10, 2), exp + std::vector<std::string>{"--shard", "auto"});
  refused(b, {"point", "experiment", "merge", "R"}, "R/trials", "trials", "R/report.json");
  succeed(b, {"JOB_COMPLETION_INDEX=1"}, exp + std::vector<std::string>{"--shard", "auto", "--shard-count", "2"});
  const auto shards = snapshot(b / "R");
  // A record cut short, one of another campaign (its campaign_hash another campaign.json's), a
  // result changed after it was written, and a record beyond the campaign's two trials: each
  // refused by its file and field.
  const fs::path rec = b / "R/trials/trial_000001.json";
  const std::string good = read_text(rec);
  write_text(rec, good.substr(0, good.size() / 2));
  refused(b, {"point", "experiment", "merge", "R"}, "R/trials/trial_000001.json", "record", "R/report.json");
  json foreign = json::parse(good);
  foreign["campaign_hash"] = "0123456789abcdef";
  write_text(rec, foreign.dump(1));
  refused(b, {"point", "experiment", "merge", "R"}, "R/trials/trial_000001.json", "campaign_hash", "R/report.json");
  std::string changed = good;
  const size_t at = changed.find_first_of("0123456789", changed.find("\"landing_px\""));
  ASSERT_NE(at, std::string::npos);
  changed[at] = changed[at] == '6' ? '5' : '6';
  write_text(rec, changed);
  refused(b, {"point", "experiment", "merge", "R"}, "R/trials/trial_000001.json", "result_hash", "R/report.json");
  write_text(rec, good);
  write_text(b / "R/trials/trial_000002.json", good);
  refused(b, {"point", "experiment", "merge", "R"}, "R/trials/trial_000002.json", "unit", "R/report.json");
  fs::remove(b / "R/trials/trial_000002.json");
  // A shard of another campaign into the folder: refused, nothing changed.
  expect_input_error(run_in(b, {}, exp + std::vector<std::string>{"--seed", "2", "--shard", "1/2"}), "R/campaign.json", 0, "campaign");
  expect_same(shards, snapshot(b / "R"), "after the refusals");
  EXPECT_EQ(succeed(b, {}, {"point", "experiment", "merge", "R"}), table);
  expect_same(snapshot(a / "R"), snapshot(b / "R"), "merged against one run");
}

TEST_F(ScaleOutCli, HandoffExperimentShardsMergeToTheBytesOfOneRun) {
  const fs::path a = dir_ / "a", b = dir_ / "b";
  fs::create_directories(a);
  fs::create_directories(b);
  const std::vector<std::string> exp = {"handoff", "experiment", "--from", "navcam", "--to", "hazcam", "--trials", "1", "--spp", "1",
                                        "--noise", "off", "--timing", "off", "--out", "R"};
  const std::string table = succeed(a, {}, exp);
  succeed(b, {}, exp + std::vector<std::string>{"--shard", "1/2"});
  const std::vector<std::string> merge = {"handoff", "experiment", "merge", "R"};
  refused(b, merge, "R/dataset", "items", "R/report.json");
  EXPECT_FALSE(fs::exists(b / "R/dataset/manifest.json"));
  succeed(b, slurm_task(1, 0, 2), exp + std::vector<std::string>{"--shard", "auto"});
  const auto shards = snapshot(b / "R");
  // The dataset's merge: an image that does not match its record, an item record written for
  // another dataset, an item that is not the plan's.
  const std::string item = json::parse(read_text(b / "R/dataset/dataset.json"))["items"][0].get<std::string>();
  const std::string image = "R/dataset/images/" + item + "/hazcam_left.png", record = "R/dataset/items/" + item + ".json";
  const std::string png = read_text(b / image), rec = read_text(b / record);
  write_text(b / image, png.substr(0, png.size() - 1));
  refused(b, merge, image, "file", "R/report.json");
  write_text(b / image, png);
  json foreign = json::parse(rec);
  foreign["dataset_hash"] = "0123456789abcdef";
  write_text(b / record, foreign.dump(1));
  refused(b, merge, record, "record", "R/report.json");
  write_text(b / record, rec);
  write_text(b / "R/dataset/items/stray.json", rec);
  refused(b, merge, "R/dataset/items/stray.json", "item", "R/report.json");
  fs::remove(b / "R/dataset/items/stray.json");
  EXPECT_FALSE(fs::exists(b / "R/dataset/manifest.json"));
  // Another campaign's shard into the folder.
  expect_input_error(run_in(b, {}, exp + std::vector<std::string>{"--seed", "2", "--shard", "1/2"}), "R/campaign.json", 0, "campaign");
  expect_same(shards, snapshot(b / "R"), "after the refusals");
  EXPECT_EQ(succeed(b, {}, merge), table);
  expect_same(snapshot(a / "R"), snapshot(b / "R"), "merged against one run");
}

// The approach's trials from a Slurm array's tasks (--shard auto), and a re-submitted task
// (--array=1 with --shard-count 3) resuming into the same folder; its merge refuses a missing
// trial and a stray one.
TEST_F(ScaleOutCli, ApproachShardsFromASlurmArrayMergeToTheBytesOfOneRun) {
  const fs::path a = dir_ / "a", b = dir_ / "b";
  fs::create_directories(a);
  fs::create_directories(b);
  const std::vector<std::string> ap = {"approach", "--ablation", "no-tracking", "--trials", "5", "--timing", "off", "--out", "R"};
  succeed(a, {}, ap);
  for (const int id : {0, 2}) succeed(b, slurm_task(id, 0, 3), ap + std::vector<std::string>{"--shard", "auto"});
  refused(b, {"approach", "merge", "R"}, "R", "trials", "R/report.json");
  succeed(b, slurm_task(1, 1, 1), ap + std::vector<std::string>{"--shard", "auto", "--shard-count", "3"});
  // A trial file beyond the campaign's five.
  fs::copy_file(b / "R/trials/trial_0000.json", b / "R/trials/trial_0005.json");
  refused(b, {"approach", "merge", "R"}, "R/trials/trial_0005.json", "trial", "R/report.json");
  fs::remove(b / "R/trials/trial_0005.json");
  succeed(b, {}, {"approach", "merge", "R"});
  expect_same(snapshot(a / "R"), snapshot(b / "R"), "merged against one run");
}

TEST_F(ScaleOutCli, ShardAutoOutsideABatchSystemIsOneLineAndLeavesNothing) {
  const std::vector<std::string> exp = {"point", "experiment", "--trials", "1", "--ranges", "6", "--spp", "1", "--out", "R"};
  expect_input_error(run_in(dir_, {}, exp + std::vector<std::string>{"--shard", "auto"}), "--shard", 0, "auto");
  expect_input_error(run_in(dir_, {"JOB_COMPLETION_INDEX=4"}, exp + std::vector<std::string>{"--shard", "auto", "--shard-count", "4"}),
                     "--shard", 0, "JOB_COMPLETION_INDEX");
  expect_input_error(run_in(dir_, {"SLURM_ARRAY_TASK_ID=1"}, {"dataset", "--plan", "pointing", "--out", "D", "--shard", "auto"}), "--shard", 0,
                     "SLURM_ARRAY_TASK_MIN");
  expect_input_error(run_in(dir_, {}, {"approach", "--out", "A", "--shard-count", "3"}), "--shard-count", 0, "3");
  expect_input_error(run_in(dir_, {}, {"handoff", "experiment", "--from", "pancam", "--to", "navcam", "--out", "H", "--shard", "1/0"}),
                     "--shard", 0, "1/0");
  EXPECT_EQ(work_entries(), std::set<std::string>{});
}

}  // namespace
