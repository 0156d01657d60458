//! The privileged expert: its prediction against the world's own stepping,
//! and its behaviour where plain ORCA fails (blind pedestrians).

use sheepdog_crowdmove::controller::{Controller, OrcaController};
use sheepdog_crowdmove::eval::{crowdnav, run_episode, Ending};
use sheepdog_crowdmove::expert::{predict, PrivilegedExpert};
use sheepdog_crowdmove::geometry::norm;
use sheepdog_crowdmove::scenes::CircleCrossing;
use sheepdog_crowdmove::world::{Action, Human, Kinematics, Robot, World, WorldConfig};

struct Straight;
impl Controller for Straight {
    fn actions(&mut self, w: &World) -> Vec<Action> {
        w.robots.iter().map(|_| Action::Unicycle { v: 1.0, w: 0.0 }).collect()
    }
}

#[test]
fn prediction_of_blind_pedestrians_equals_the_world_stepping_them() {
    // CrowdNav's pedestrians do not see the robot, so their future is a
    // function of the present alone: the prediction must be exact.
    let sc = CircleCrossing::default();
    let mut rng = sheepdog_crowdmove::rng(42);
    let mut world = sc.build(&mut rng, &WorldConfig::default());
    for _ in 0..3 {
        world.step(&[Action::Unicycle { v: 1.0, w: 0.0 }]);
    }
    let pred = predict(&world, 10);
    for k in 1..=10 {
        world.step(&[Action::Unicycle { v: 0.5, w: 0.3 }]);
        for (j, h) in world.humans.iter().enumerate() {
            assert!(norm([h.pos[0] - pred.humans[k][j][0], h.pos[1] - pred.humans[k][j][1]]) < 1e-12, "step {k} human {j}");
        }
    }
}

#[test]
fn expert_steps_aside_for_a_blind_walker_head_on() {
    let build = || {
        let mut w = World::new(WorldConfig::default(), sheepdog_crowdmove::rng(0));
        w.robots.push(Robot::new([0.0, -4.0], [0.0, 4.0], Kinematics::Unicycle));
        w.humans.push(Human { pos: [0.02, 4.0], vel: [0.0, 0.0], goal: [0.02, -4.0], radius: 0.3, v_pref: 1.0 });
        w.reset_scans();
        w
    };
    let mut w = build();
    let (endings, ..) = run_episode(&mut w, &mut Straight, 25.0, 0.2);
    assert_eq!(endings, vec![Ending::Collided], "the walker does not see the robot");
    let mut w = build();
    let (endings, _, _, min_gap) = run_episode(&mut w, &mut PrivilegedExpert::default(), 25.0, 0.2);
    let Ending::Arrived { time_s } = endings[0] else { panic!("{endings:?}") };
    // 7.7 m at 1 m/s plus the detour.
    assert!(time_s < 10.0, "{time_s}");
    assert!(min_gap > 0.0, "{min_gap}");
}

#[test]
fn expert_succeeds_where_orca_collides_on_circle_crossing() {
    // 100 episodes of a test seed (neither the evaluation seed 1000 nor the
    // seed 7 the expert's parameters were chosen on).
    let sc = CircleCrossing::default();
    let e = crowdnav(&sc, 100, 3, &mut PrivilegedExpert::default(), &|| {});
    let o = crowdnav(&sc, 100, 3, &mut OrcaController::baseline(), &|| {});
    assert!(e.success >= 0.97, "expert {e:?}");
    assert!(e.time_s < 10.6, "expert {e:?}");
    assert!(o.collision > 0.3, "orca {o:?}");
}
