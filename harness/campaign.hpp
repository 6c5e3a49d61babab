#pragma once
// Campaigns run as shards on several machines (docs/scale-out.md): which shard a process is, from
// `--shard K/N` or from a batch system's array variables (`--shard auto`), and the folder a
// sharded campaign's processes share: its identity (campaign.json) and one record per unit of
// work, each written atomically by the one shard that owns the unit, read back by the merge.
#include <filesystem>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mastsim::harness {

struct Shard {
  int k = 1, n = 1;  // this is shard k of n (1-based); unit i belongs to shard (i mod n) + 1
  bool owns(long long unit) const { return unit % n == k - 1; }
};
// "K/N" with 1 <= K <= N <= 100000; InputError naming --shard otherwise.
Shard parse_shard(const std::string& spec);

// The environment `--shard auto` reads: a variable's value, nullptr when it is not set.
using Environment = std::function<const char*(const char*)>;
// The process's own environment (std::getenv).
Environment process_environment();

// `--shard` as given, "K/N" or "auto", and `--shard-count` (0: not given). auto:
//  - a Slurm job array's task (SLURM_ARRAY_TASK_ID set): ID - SLURM_ARRAY_TASK_MIN + 1 of
//    SLURM_ARRAY_TASK_COUNT, the array one range of indices (SLURM_ARRAY_TASK_STEP, when set, its
//    step). With a count, ID + 1 of count: the indices are the shards' numbers from 0, which is
//    what a re-submission of some of an array's tasks (--array=1,4) needs;
//  - a Kubernetes Indexed Job's pod (JOB_COMPLETION_INDEX set): index + 1 of the count, which
//    must be given (the Job's completions).
// Anything else (neither set, both set, a value that is not a whole number, a task outside its
// array or count) is an InputError naming --shard and the variable.
Shard resolve_shard(const std::string& spec, int count, const Environment& env);

// A hash of a folder's regular files (names and contents, not recursive), as a campaign's
// identity records a calibration folder (--cal).
std::string folder_hash(const std::filesystem::path& dir, const std::string& flag);

// A merge's check that a shards' folder holds only what they write: InputError naming the first
// entry of `dir` that is not in `expected` (nor a killed write's temporary), with `field` and a
// message that says what it should have been (`what`: "a record of this campaign (it has 30)").
void refuse_strangers(const std::filesystem::path& dir, const std::set<std::string>& expected, const std::string& field,
                      const std::string& what);

// A campaign folder: OUT/campaign.json holds the campaign's identity (every input that changes
// its results), OUT/<units>/<unit>_NNNNNN.json one record per unit of work:
// {"campaign_hash", "unit", "result", "result_hash"}. Every shard writes the same campaign.json
// and only its own units' records, atomically, so a shard run again (re-queued after a node
// failure, or resumed) keeps the records already there and rewrites nothing else.
class CampaignFolder {
 public:
  // `kind` names the campaign in messages ("point experiment"); `key` is the identity's field
  // that marks it ("mastsim_point_experiment"), `units` the records' folder and `unit` their
  // names' prefix (OUT/trials/trial_000012.json).
  CampaignFolder(std::filesystem::path out, nlohmann::json identity, std::string kind, std::string key, std::string units, std::string unit);

  // The folder of a merge: its campaign.json read back; InputError when it is missing or not
  // this kind of campaign.
  static CampaignFolder open(const std::filesystem::path& out, const std::string& kind, const std::string& key,
                             const std::string& units, const std::string& unit);

  const nlohmann::json& identity() const { return identity_; }
  const std::filesystem::path& out() const { return out_; }

  // Refuses (InputError, nothing written) a folder that holds another campaign, or that exists,
  // is not empty and holds none.
  void check() const;
  // The record of `unit` when it is there, intact and of this campaign (a run resumes past it).
  std::optional<nlohmann::json> done(long long unit) const;
  // Writes `result` as the record of `unit` (and campaign.json first, when it is not there).
  void write(long long unit, const nlohmann::json& result) const;
  // Writes campaign.json when it is not there (a shard that owns no unit still marks the folder).
  void create() const;
  // The merge: the results of units 0 .. count - 1 in order. InputError naming the file and the
  // field for a missing, damaged or foreign record, or a file in the records' folder that is
  // not one of them; nothing is written.
  std::vector<nlohmann::json> collect(long long count) const;

  std::filesystem::path record_path(long long unit) const;

 private:
  std::filesystem::path out_;
  nlohmann::json identity_;
  std::string kind_, key_, units_, unit_, hash_;
};

}  // namespace mastsim::harness
