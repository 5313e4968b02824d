// The NT4 publisher: capture threads hand it one CameraSnapshot per frame (lock-free, newest wins), and the
// network thread turns the newest of each camera into the topic sets that camera has switched on.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/fw/nt4/client.hpp"
#include "fovea/fw/nt4/snapshot.hpp"
#include "fovea/fw/nt4/topic_sets.hpp"
#include "fovea/fw/nt4/tsp.hpp"

namespace fovea::fw::nt4 {

/// A single-writer single-reader triple buffer: the writer never waits, the reader gets the newest snapshot,
/// and a snapshot the reader never took is counted as replaced (the bounded queue, depth one, newest wins).
class SnapshotSlot {
 public:
  /// Capture thread: copies `snapshot` in (no allocation, no lock).
  void write(const CameraSnapshot& snapshot, std::int64_t enqueue_us);
  /// Network thread: the newest snapshot written since the last take, or nullptr.
  const CameraSnapshot* take(std::int64_t& enqueue_us);
  [[nodiscard]] std::uint64_t replaced() const { return replaced_.load(std::memory_order_relaxed); }

 private:
  static constexpr std::uint8_t kFresh = 0x4;
  std::array<CameraSnapshot, 3> buffers_{};
  std::array<std::int64_t, 3> enqueue_us_{};
  std::atomic<std::uint8_t> middle_{1};  // index of the shared buffer | kFresh
  std::uint8_t back_ = 0;                // writer's
  std::uint8_t front_ = 2;               // reader's
  std::atomic<std::uint64_t> replaced_{0};
};

struct PublisherCamera {
  std::string name;  ///< the board's camera name: /fovea/<name>/
  TopicSets sets;
  /// Subscribe to the robot's robot_orientation_set of this camera's Limelight name, whichever sets it publishes
  /// (robot code sets it through LimelightHelpers whatever it reads back); off for the daemon's fused pose.
  bool robot_inputs = true;
};

struct PublisherOptions {
  ClientOptions client;
  std::vector<PublisherCamera> cameras;
  FieldSize field;
  std::string version = "fovea";  ///< published as /photonvision/version when a camera has the PhotonVision set
  /// PhotonVision's UDP time sync (TSP v1) to the NT4 server's host, run when a camera has the PhotonVision set:
  /// its offset stamps the packed results and its pongs are their `timeSinceLastPong` (docs/NT4.md).
  bool tsp = true;
  std::uint16_t tsp_port = 0;  ///< 0: the NT4 port's number (both 5810 on a robot: TSP is UDP, NT4 TCP)
};

class Publisher {
 public:
  /// Registers every topic of every camera's sets (allocates; kInvalidConfig for no cameras, an empty or
  /// duplicate name).
  [[nodiscard]] static Expected<std::unique_ptr<Publisher>> create(PublisherOptions options);
  ~Publisher();
  Publisher(const Publisher&) = delete;
  Publisher& operator=(const Publisher&) = delete;

  [[nodiscard]] Status start();
  void stop();

  /// Capture thread of camera `camera`: hands over this frame's results. Never blocks, never allocates; a
  /// result the network thread has not taken yet is replaced by this one.
  void publish(std::size_t camera, const CameraSnapshot& snapshot);

  /// Limelight `robot_orientation_set` of camera `camera` as the robot wrote it ([yaw, yaw rate, pitch, pitch
  /// rate, roll, roll rate], degrees), for the pipelines' gyro priors. Lock-free; invalid until received, and for
  /// a camera without robot inputs.
  [[nodiscard]] InputSlot::Sample robotOrientation(std::size_t camera) const;
  /// Results of camera `camera` replaced before the network thread took them.
  [[nodiscard]] std::uint64_t replaced(std::size_t camera) const;
  [[nodiscard]] ClientStatus status() const { return client_->status(); }
  /// Server time - local time (lock-free; 0 before the first sync).
  [[nodiscard]] std::int64_t serverOffsetUs() const { return client_->offsetUs(); }
  /// The TSP client's state (all zero when it does not run).
  [[nodiscard]] tsp::ClientStatus tspStatus() const { return tsp_ ? tsp_->status() : tsp::ClientStatus{}; }
  Client& client() { return *client_; }

  /// Moves each camera's newest snapshot into `core`'s topics (only once `core` is synced). The network thread
  /// calls it; tests call it on a core they drive by hand. Allocates nothing.
  void pump(ClientCore& core, std::int64_t now_us);

 private:
  struct CameraState;
  explicit Publisher(PublisherOptions options);
  void registerTopics();
  void encode(ClientCore& core, CameraState& cam, const CameraSnapshot& s, std::int64_t enqueue_us,
              std::int64_t now_us);

  PublisherOptions options_;
  std::unique_ptr<Client> client_;
  std::unique_ptr<tsp::Client> tsp_;
  std::vector<std::unique_ptr<CameraState>> cameras_;
  std::vector<int> static_topics_;  // schemas and version, set once
};

}  // namespace fovea::fw::nt4
