//! The training world and the ORCA baseline against closed forms and the
//! published CrowdNav behaviour.

use sheepdog_crowdmove::controller::{Controller, OrcaController};
use sheepdog_crowdmove::eval::{crowdnav, robot_circle, run_episode, Ending};
use sheepdog_crowdmove::geometry::norm;
use sheepdog_crowdmove::scenes::{circle_radius_for, CircleCrossing};
use sheepdog_crowdmove::world::{Action, Disc, Kinematics, Robot, Status, World, WorldConfig};

struct Straight;
impl Controller for Straight {
    fn actions(&mut self, w: &World) -> Vec<Action> {
        w.robots.iter().map(|_| Action::Unicycle { v: 1.0, w: 0.0 }).collect()
    }
}

#[test]
fn driving_into_a_pole_collides_when_the_gap_closes() {
    let mut w = World::new(WorldConfig { dt: 0.25, ..Default::default() }, sheepdog_crowdmove::rng(0));
    w.robots.push(Robot::new([0.0, 0.0], [10.0, 0.0], Kinematics::Unicycle));
    w.discs.push(Disc { pos: [3.0, 0.0], radius: 0.21 });
    w.reset_scans();
    let (endings, ..) = run_episode(&mut w, &mut Straight, 25.0, 0.2);
    assert_eq!(endings, vec![Ending::Collided]);
    // Contact at 3 - 0.21 - 0.3 = 2.49 m, reached during the step ending at 2.5 s.
    let Status::Collided { time_s } = w.robots[0].status else { panic!() };
    assert!((time_s - 2.5).abs() < 1e-9, "{time_s}");
}

#[test]
fn an_empty_straight_run_arrives_at_the_straight_line_time() {
    let mut w = World::new(WorldConfig { dt: 0.25, ..Default::default() }, sheepdog_crowdmove::rng(0));
    w.robots.push(Robot::new([0.0, 0.0], [8.0, 0.0], Kinematics::Unicycle));
    w.reset_scans();
    let (endings, ..) = run_episode(&mut w, &mut Straight, 25.0, 0.2);
    // Within 0.3 m of the goal after 7.75 s (7.75 m).
    assert_eq!(endings, vec![Ending::Arrived { time_s: 7.75 }]);
}

#[test]
fn circle_crossing_places_humans_as_crowdnav_does() {
    let cc = CircleCrossing::default();
    for seed in 0..20 {
        let w = cc.build(&mut sheepdog_crowdmove::rng(seed), &WorldConfig::default());
        assert_eq!(w.humans.len(), 5);
        assert_eq!(w.robots[0].pos, [0.0, -4.0]);
        for (i, h) in w.humans.iter().enumerate() {
            assert_eq!(h.goal, [-h.pos[0], -h.pos[1]]);
            // On the circle within the noise of v_pref / 2 per axis.
            assert!((norm(h.pos) - 4.0).abs() <= 0.5 * 2f64.sqrt() + 1e-9);
            for o in &w.humans[i + 1..] {
                assert!(norm([h.pos[0] - o.pos[0], h.pos[1] - o.pos[1]]) >= 0.8 - 1e-9);
            }
        }
    }
}

#[test]
fn orca_robot_collides_with_blind_humans_but_not_with_reciprocating_ones() {
    // CrowdNav's finding: an ORCA robot invisible to the humans assumes
    // they share the avoidance and collides often (0.57 published); with
    // humans that see it, ORCA is collision-free.
    let blind = crowdnav(&CircleCrossing::default(), 60, 7, &mut OrcaController::baseline(), &|| {});
    assert!(blind.collision > 0.15 && blind.collision < 0.9, "{blind:?}");
    let seen = crowdnav(&CircleCrossing { robot_visible: true, ..Default::default() }, 60, 7, &mut OrcaController::baseline(), &|| {});
    assert!(seen.collision <= 0.02 && seen.success >= 0.95, "{seen:?}");
    // The expert takes all the avoidance toward blind humans, with a margin.
    let expert = crowdnav(&CircleCrossing::default(), 60, 7, &mut OrcaController::expert(), &|| {});
    assert!(expert.collision < blind.collision, "{expert:?} vs {blind:?}");
}

#[test]
fn reciprocating_orca_robots_never_touch_in_the_multi_robot_circle() {
    // ORCA's guarantee among agents that all run it: no contact. (Unicycle
    // ORCA robots jam in the circle's centre and time out; the benchmark
    // reports that as it is.)
    for n in [4, 10] {
        let r = robot_circle(n, circle_radius_for(n), 60.0, &mut OrcaController::keep_right());
        assert_eq!(r.collision, 0.0, "{r:?}");
    }
}
