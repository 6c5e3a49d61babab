#include "harness/campaign.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <set>

#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/hash.hpp"
#include "io/json.hpp"

namespace mastsim::harness {

namespace fs = std::filesystem;
using nlohmann::json;

Shard parse_shard(const std::string& spec) {
  const auto slash = spec.find('/');
  Shard s;
  try {
    if (slash == std::string::npos) throw std::invalid_argument("");
    size_t a = 0, b = 0;
    s.k = std::stoi(spec.substr(0, slash), &a);
    s.n = std::stoi(spec.substr(slash + 1), &b);
    if (a != slash || b != spec.size() - slash - 1) throw std::invalid_argument("");
  } catch (const std::exception&) {
    throw InputError("--shard", 0, spec, "expected K/N or auto, as in --shard 2/3");
  }
  if (s.n < 1 || s.n > 100000 || s.k < 1 || s.k > s.n) throw InputError("--shard", 0, spec, "needs 1 <= K <= N <= 100000");
  return s;
}

Environment process_environment() {
  return [](const char* name) -> const char* { return std::getenv(name); };
}

namespace campaign_detail {

// A variable's value as a whole number >= 0 (at most 10^9); InputError naming it otherwise.
long long env_number(const Environment& env, const char* name, const std::string& why) {
  const char* v = env(name);
  if (!v) throw InputError("--shard", 0, name, "not set (" + why + ")");
  const std::string s = v;
  char* end = nullptr;
  errno = 0;
  const long long x = std::strtoll(s.c_str(), &end, 10);
  if (s.empty() || end != s.c_str() + s.size() || errno != 0 || x < 0 || x > 1000000000LL || !std::isdigit(static_cast<unsigned char>(s[0])))
    throw InputError("--shard", 0, name, "'" + s + "' is not a whole number >= 0");
  return x;
}

Shard checked(long long k, long long n, const std::string& field, const std::string& what) {
  if (n < 1 || n > 100000) throw InputError("--shard", 0, field, what + ": " + std::to_string(n) + " shards; 1 to 100000 are allowed");
  if (k < 1 || k > n)
    throw InputError("--shard", 0, field, what + ": shard " + std::to_string(k) + " of " + std::to_string(n) + " is outside 1.." + std::to_string(n));
  return {static_cast<int>(k), static_cast<int>(n)};
}

}  // namespace campaign_detail

Shard resolve_shard(const std::string& spec, int count, const Environment& env) {
  namespace d = campaign_detail;
  if (spec != "auto") {
    if (count != 0) throw InputError("--shard-count", 0, std::to_string(count), "only with --shard auto");
    return parse_shard(spec);
  }
  if (count < 0 || count > 100000) throw InputError("--shard-count", 0, std::to_string(count), "must be 1 to 100000");
  const bool slurm = env("SLURM_ARRAY_TASK_ID") != nullptr, k8s = env("JOB_COMPLETION_INDEX") != nullptr;
  if (slurm && k8s)
    throw InputError("--shard", 0, "auto",
                     "both SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX are set: it is not clear which batch system runs this; give --shard K/N");
  if (k8s) {
    const long long index = d::env_number(env, "JOB_COMPLETION_INDEX", "");
    if (count == 0)
      throw InputError("--shard-count", 0, "", "needed with a Kubernetes Indexed Job (JOB_COMPLETION_INDEX is set): give the Job's completions");
    return d::checked(index + 1, count, "JOB_COMPLETION_INDEX", "index " + std::to_string(index) + " of --shard-count " + std::to_string(count));
  }
  if (!slurm)
    throw InputError("--shard", 0, "auto",
                     "neither SLURM_ARRAY_TASK_ID (a task of a Slurm job array) nor JOB_COMPLETION_INDEX (a pod of a Kubernetes "
                     "Indexed Job) is set; give --shard K/N");
  const long long id = d::env_number(env, "SLURM_ARRAY_TASK_ID", "");
  if (count > 0) return d::checked(id + 1, count, "SLURM_ARRAY_TASK_ID", "task " + std::to_string(id) + " of --shard-count " + std::to_string(count));
  const std::string why = "SLURM_ARRAY_TASK_ID is set; Slurm sets it with the array's min and count";
  const long long min = d::env_number(env, "SLURM_ARRAY_TASK_MIN", why);
  const long long n = d::env_number(env, "SLURM_ARRAY_TASK_COUNT", why);
  const long long step = env("SLURM_ARRAY_TASK_STEP") ? d::env_number(env, "SLURM_ARRAY_TASK_STEP", "") : 1;
  const std::string irregular = "the array is not one range of indices with one step (as --array=0-9 or 0-18:2): give --shard-count N and number the tasks from 0";
  if (step < 1 || id < min || (id - min) % step != 0) throw InputError("--shard", 0, "SLURM_ARRAY_TASK_ID", irregular);
  if (env("SLURM_ARRAY_TASK_MAX")) {
    const long long max = d::env_number(env, "SLURM_ARRAY_TASK_MAX", "");
    if (max < min || (max - min) % step != 0 || (max - min) / step + 1 != n) throw InputError("--shard", 0, "SLURM_ARRAY_TASK_MAX", irregular);
  }
  return d::checked((id - min) / step + 1, n, "SLURM_ARRAY_TASK_ID",
                    "task " + std::to_string(id) + " of an array from " + std::to_string(min) + " with " + std::to_string(n) + " tasks");
}

std::string folder_hash(const fs::path& dir, const std::string& flag) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(flag, 0, dir.string(), "is not a folder");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::string all;
  for (const fs::path& f : files) all += f.filename().string() + "\n" + io::read_text_file(f, flag) + "\n";
  return hash_hex(hash_bytes(all));
}

void refuse_strangers(const fs::path& dir, const std::set<std::string>& expected, const std::string& field, const std::string& what) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return;
  std::vector<fs::path> strangers;
  for (const auto& e : fs::directory_iterator(dir))
    if (!expected.count(e.path().filename().string()) && !is_atomic_temporary(e.path())) strangers.push_back(e.path());
  if (strangers.empty()) return;
  std::sort(strangers.begin(), strangers.end());
  throw InputError(strangers[0].string(), 0, field, "not " + what + ": remove it, or merge the folder it belongs to");
}

// ---- the campaign folder --------------------------------------------------------------------

CampaignFolder::CampaignFolder(fs::path out, json identity, std::string kind, std::string key, std::string units, std::string unit)
    : out_(std::move(out)),
      identity_(std::move(identity)),
      kind_(std::move(kind)),
      key_(std::move(key)),
      units_(std::move(units)),
      unit_(std::move(unit)) {
  hash_ = hash_hex(hash_bytes(identity_.dump()));
}

CampaignFolder CampaignFolder::open(const fs::path& out, const std::string& kind, const std::string& key, const std::string& units,
                                    const std::string& unit) {
  const fs::path c = out / "campaign.json";
  std::error_code ec;
  if (!fs::is_regular_file(c, ec)) throw InputError(c.string(), 0, "campaign", "missing: not a " + kind + " campaign folder");
  json id;
  try {
    id = json::parse(io::read_text_file(c, "campaign"));
  } catch (const json::exception& e) {
    throw InputError(c.string(), 0, "campaign", std::string("damaged: ") + e.what());
  }
  if (!id.is_object() || !id.contains(key)) throw InputError(c.string(), 0, key, "missing: not a " + kind + " campaign");
  return CampaignFolder(out, std::move(id), kind, key, units, unit);
}

void CampaignFolder::check() const {
  const fs::path c = out_ / "campaign.json";
  std::error_code ec;
  if (fs::exists(c, ec)) {
    json old;
    try {
      old = json::parse(io::read_text_file(c, "campaign"));
    } catch (const json::exception&) {
      throw InputError(c.string(), 0, "campaign", "damaged; use a new --out");
    }
    if (old != identity_)
      throw InputError(c.string(), 0, "campaign", "the folder holds another " + kind_ + " campaign (other inputs or version); use a new --out");
  } else if (fs::exists(out_, ec) && (!fs::is_directory(out_, ec) || !fs::is_empty(out_, ec))) {
    throw InputError(out_.string(), 0, "--out", "exists and holds no " + kind_ + " campaign; use a new --out");
  }
}

fs::path CampaignFolder::record_path(long long unit) const {
  char b[48];
  std::snprintf(b, sizeof b, "_%06lld.json", unit);
  return out_ / units_ / (unit_ + b);
}

namespace campaign_detail {

// The record's result when it is intact and of the campaign; otherwise the reason.
std::optional<json> read_record(const fs::path& p, const std::string& campaign_hash, long long unit, std::string& why,
                                std::string& field) {
  json r;
  try {
    r = json::parse(io::read_text_file(p, "record"));
  } catch (const std::exception& e) {
    why = "damaged (not JSON): run its shard again";
    field = "record";
    return std::nullopt;
  }
  if (!r.is_object() || !r.contains("result") || !r["result_hash"].is_string() || !r["campaign_hash"].is_string() ||
      !r["unit"].is_number_integer()) {
    why = "damaged (fields missing): run its shard again";
    field = "record";
    return std::nullopt;
  }
  if (r["campaign_hash"] != campaign_hash) {
    why = "written for another campaign (its campaign_hash is not this folder's campaign.json's)";
    field = "campaign_hash";
    return std::nullopt;
  }
  if (r["unit"] != unit) {
    why = "holds unit " + r["unit"].dump() + ", not " + std::to_string(unit);
    field = "unit";
    return std::nullopt;
  }
  if (r["result_hash"] != hash_hex(hash_bytes(r["result"].dump()))) {
    why = "damaged (its result does not match result_hash): run its shard again";
    field = "result_hash";
    return std::nullopt;
  }
  return std::move(r["result"]);
}

}  // namespace campaign_detail

std::optional<json> CampaignFolder::done(long long unit) const {
  std::error_code ec;
  const fs::path p = record_path(unit);
  if (!fs::is_regular_file(p, ec)) return std::nullopt;
  std::string why, field;
  return campaign_detail::read_record(p, hash_, unit, why, field);
}

void CampaignFolder::create() const {
  std::error_code ec;
  if (fs::is_regular_file(out_ / "campaign.json", ec)) return;
  fs::create_directories(out_ / units_);
  write_file_atomic(out_ / "campaign.json", identity_.dump(1) + "\n");
}

void CampaignFolder::write(long long unit, const json& result) const {
  create();
  const json r = {{"campaign_hash", hash_}, {"unit", unit}, {"result", result}, {"result_hash", hash_hex(hash_bytes(result.dump()))}};
  write_file_atomic(record_path(unit), r.dump(1) + "\n");
}

std::vector<json> CampaignFolder::collect(long long count) const {
  std::error_code ec;
  const fs::path dir = out_ / units_;
  std::set<std::string> expected;
  for (long long u = 0; u < count; ++u) expected.insert(record_path(u).filename().string());
  refuse_strangers(dir, expected, "unit", "a record of this campaign (it has " + std::to_string(count) + ")");
  std::vector<json> out;
  std::vector<long long> missing;
  for (long long u = 0; u < count; ++u) {
    const fs::path p = record_path(u);
    if (!fs::is_regular_file(p, ec)) {
      missing.push_back(u);
      continue;
    }
    std::string why, field;
    std::optional<json> r = campaign_detail::read_record(p, hash_, u, why, field);
    if (!r) throw InputError(p.string(), 0, field, why);
    out.push_back(std::move(*r));
  }
  if (!missing.empty())
    throw InputError(dir.string(), 0, units_,
                     std::to_string(missing.size()) + " of " + std::to_string(count) + " records missing, the first " +
                         record_path(missing[0]).filename().string() + ": run the shard that holds it");
  return out;
}

}  // namespace mastsim::harness
