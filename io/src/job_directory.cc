#include "powerflex/io/job_directory.h"

#include <filesystem>
#include <stdexcept>
#include <system_error>
#include <utility>

#include "powerflex/io/atomic_file.h"
#include "powerflex/io/errors.h"
#include "powerflex/io/model_set_io.h"
#include "powerflex/io/run_outputs.h"

namespace powerflex::io {

namespace fs = std::filesystem;

JobDirectory::JobDirectory(std::string dir, std::string config_digest, std::string cycle_digest)
    : dir_(std::move(dir)),
      config_digest_(std::move(config_digest)),
      cycle_digest_(std::move(cycle_digest)) {
  std::error_code ec;
  fs::create_directories(dir_ + "/steps", ec);
  if (ec) throw std::runtime_error(dir_ + "/steps: cannot create the directory: " + ec.message());
}

std::string JobDirectory::CheckpointPath(int k) const {
  return dir_ + "/steps/phi_" + std::to_string(k) + ".json";
}

ResumedSteps JobDirectory::LoadCheckpoints(AdpModelSet* set) const {
  ResumedSteps out;
  const int n = set->steps();
  int k = n - 1;
  for (; k >= 0; --k) {
    const std::string path = CheckpointPath(k);
    if (!fs::exists(path)) break;
    try {
      LoadModelStepJson(path, config_digest_, cycle_digest_, k, set);
    } catch (const LoadError& e) {
      out.refused.push_back({k, e.what()});
      std::error_code ec;
      fs::rename(path, path + ".corrupt", ec);
      break;
    }
  }
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir_ + "/steps", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.size() > 4 && name.compare(name.size() - 4, 4, ".tmp") == 0) {
      fs::remove(entry.path(), ec);  // a write that a crash interrupted
    }
  }
  for (int j = k - 1; j >= 0; --j) {
    if (fs::exists(CheckpointPath(j))) fs::remove(CheckpointPath(j), ec);
  }
  out.steps = n - 1 - k;
  return out;
}

void JobDirectory::SaveCheckpoint(const AdpModelSet& set, int k) const {
  SaveModelStepJson(CheckpointPath(k), set, k, config_digest_, cycle_digest_);
}

void JobDirectory::OpenFits(const AdpModelSet& resumed) {
  const std::string path = dir_ + "/fits.csv";
  // Keep the rows of the resumed steps (whole lines only: a crash may have torn the last).
  std::vector<std::string> keep;
  {
    std::ifstream in(path);
    std::string line;
    bool header = true;
    while (in && std::getline(in, line)) {
      if (header) {
        header = false;
        continue;
      }
      if (in.eof()) break;  // no newline: torn
      const std::size_t comma = line.find(',');
      if (comma == std::string::npos) continue;
      try {
        const int k = std::stoi(line.substr(0, comma));
        if (k >= 0 && k < resumed.steps() && resumed.Has(k)) keep.push_back(line);
      } catch (const std::exception&) {
      }
    }
  }
  fits_ = std::ofstream(path, std::ios::trunc);
  if (!fits_) throw std::runtime_error(path + ": cannot open for writing");
  fits_ << FitsCsvHeader();
  for (const std::string& l : keep) fits_ << l << '\n';
  fits_ << std::flush;
}

void JobDirectory::AppendFit(const AdpStepReport& report) {
  fits_ << FitsCsvRow(report) << std::flush;
  if (!fits_) throw std::runtime_error(dir_ + "/fits.csv: write failed");
}

void JobDirectory::CloseFits() { fits_.close(); }

void JobDirectory::WriteReach(const std::vector<ReachReport>& reports) const {
  WriteFileAtomically(dir_ + "/reach.csv", ReachCsv(reports));
}

void JobDirectory::WriteModelSet(const AdpModelSet& set) const {
  SaveModelSetJson(dir_ + "/model_set.json", set, config_digest_, cycle_digest_);
}

void JobDirectory::WriteSummary(const nlohmann::json& summary) const {
  WriteFileAtomically(dir_ + "/summary.json", summary.dump(2) + "\n");
}

}  // namespace powerflex::io
